"""Gesture recognition: skeleton layouts, ST-GCN, datasets, training, streaming recogniser.

- :mod:`~hatp.recognition.layouts`: what a keypoint array means (built-ins and YAML).
- :mod:`~hatp.recognition.graph`: the partitioned adjacency the network convolves over.
- :mod:`~hatp.recognition.model`: the ST-GCN and :class:`~hatp.recognition.model.GestureModel`
  (one model file: weights, layout, classes, preprocessing).
- :mod:`~hatp.recognition.data`: the ``.npz`` dataset format, loaders, preprocessing, augmentation.
- :mod:`~hatp.recognition.synthetic`: synthetic draping-cell gestures (the shipped model's data).
- :mod:`~hatp.recognition.datasets`: datasets by name (public, synthetic, or a ``.npz``).
- :mod:`~hatp.recognition.train` and :mod:`~hatp.recognition.evaluate`: training and figures.
- :mod:`~hatp.recognition.stream`: live frames in,
  :class:`~hatp.recognition.stream.RecognisedGesture` out.

torch is needed by everything but :mod:`~hatp.recognition.layouts` and
:mod:`~hatp.recognition.graph`; install the ``recognition`` extra.
"""
