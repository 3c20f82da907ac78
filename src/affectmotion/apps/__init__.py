"""Applications on top of the library: renders, the live view, the perceptual study, the demo."""
