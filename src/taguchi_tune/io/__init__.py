"""The user's files: reading them with errors that say where (TOML configuration, CSV tables),
checking the names and numbers in them at the door (``names``, ``values``), and writing every
output file safely (``output``; docs/errors.md)."""
