"""Wire formats only, sans-I/O: bytes in, values out; values in, bytes out."""
