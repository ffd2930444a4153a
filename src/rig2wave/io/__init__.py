"""File IO shared by every stage: atomic writes, checked image reading."""
