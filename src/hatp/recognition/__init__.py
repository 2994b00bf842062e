"""Gesture recognition: skeleton layouts, ST-GCN, datasets, training, streaming recogniser."""
