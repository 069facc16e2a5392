"""Type stub of the build record the kernel's CMake build writes beside the module."""

ISA: str
