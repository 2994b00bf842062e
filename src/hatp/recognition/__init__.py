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
- :mod:`~hatp.recognition.retarget`: one layout's joints into another's, a camera's optical
  frame into hatp's axes.
- :mod:`~hatp.recognition.markers`: body-tracking MarkerArrays (Azure Kinect ROS driver) into
  ``k4abt32`` frames; :mod:`~hatp.recognition.bags`: recorded ROS 2 bags of them into streams
  (rosbags, the ``ros2`` extra).

torch is needed by everything but :mod:`~hatp.recognition.layouts` and
:mod:`~hatp.recognition.graph`; install the ``recognition`` extra.
"""
