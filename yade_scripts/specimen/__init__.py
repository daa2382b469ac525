"""The YADE specimen: packing genesis and cache, bonded bodies, the base engines."""
