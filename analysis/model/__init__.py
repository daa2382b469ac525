"""The model: the flat-joint law and its parameter mapping, the parameter contract, specimen geometry and outlines."""
