"""Files: arm files (TOML) in and out (layer 5)."""
