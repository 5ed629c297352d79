"""The study's experiments: demo trials recorded to bags, ablation runs and the whole study
(docs/design.md §2.1), above the analyses they feed and below the command line that starts them."""
