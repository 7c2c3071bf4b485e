"""Wing models: the plate finite elements, the hawkmoth forewing, and import/check/plot tools."""
