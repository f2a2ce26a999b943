"""One-off studies beside the campaigns (each a script; run from the repository root)."""
