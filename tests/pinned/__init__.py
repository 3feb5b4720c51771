"""The published results, pinned: `paper.toml`, its extraction and its regeneration."""
