"""`synth report`: a Markdown report of a pipeline, written from its cached runs only."""
