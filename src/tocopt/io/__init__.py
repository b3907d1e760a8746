"""Files: result files written and read back (results), and atomic writes (atomic)."""
