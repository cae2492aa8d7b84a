"""A hand-built policy graph on MiniGrid DoorKey: the `synth demo` stage."""
