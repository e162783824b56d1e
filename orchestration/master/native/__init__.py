"""C sources of the compiled stepping kernel (package data)."""
