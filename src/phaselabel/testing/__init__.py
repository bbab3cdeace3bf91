"""Test-data machinery: synthetic datasets written to disk in the real formats, for tests, benchmarks and the sample.

* :mod:`~phaselabel.testing.lerobot_writer`: scripted episodes as LeRobot v2.1 / v3.0 datasets
  (Galaxea or BEHAVIOR-1K layout) and the bundled demo dataset;
* :mod:`~phaselabel.testing.joint_layouts`: joint-only LeRobot layouts with the published names — a
  Unitree G1 with Inspire or Dex3 hands, a 7-DoF-arm + 10-joint-hand robot, ALOHA, SO-101
  (:func:`~phaselabel.testing.joint_layouts.write_joint_dataset`,
  :func:`~phaselabel.testing.joint_layouts.layout_episode`);
* :mod:`~phaselabel.testing.lerobot_files`: the LeRobot files (parquet, mp4, metadata, statistics)
  both write from a layout's plan;
* :mod:`~phaselabel.testing.rlds_writer`: scripted episodes as Galaxea RLDS (TFDS) builds;
* :mod:`~phaselabel.testing.render`: camera images that follow a scripted episode's motion.

Nothing in the library's reading and labelling path imports this package. Each module imports the
optional dependencies it needs (PyAV, Pillow, ``tfrecord``) only when it writes, and raises
:class:`~phaselabel.errors.MissingExtraError` naming the extra when one is missing.
"""
