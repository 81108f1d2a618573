"""ArduPlane's semantics, pure: the GUIDED mode machine, its commands, the fence, the
parameter table and the lateral navigation. Nothing here knows the world or the wire."""
