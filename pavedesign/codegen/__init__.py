"""C code generation for the controllers (issue 7)."""
