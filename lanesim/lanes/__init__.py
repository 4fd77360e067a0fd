"""Lane detection on lanesim's frames and on ordinary camera images."""
