"""Sensor models of the test bench: what the robot's camera, LiDAR and odometry report.

- :mod:`~harness.sensor_models.camera`: RGB camera (Embree ray casting or TinyRenderer, per-pixel tags,
  analytic ground, sky).
- :mod:`~harness.sensor_models.lidar`: VLP-16 (Embree over the world's triangles, grass scattering).
- :mod:`~harness.sensor_models.odometry`: legged odometry with noise and drift.
- :mod:`~harness.sensor_models.corruptions`: pure corruptors (low light, motion blur, leaves on the lens,
  range noise, dropout, grass scattering) of (clean reading, conditions, rng).
- :mod:`~harness.sensor_models.timing`: periods and latencies on the simulation clock.
- :mod:`~harness.sensor_models.mounts`: sensor poses in the world and in the footprint frame.

:class:`harness.sim_world.SimWorld` puts them on a robot in a world.
"""

RENDERERS: tuple[str, ...] = ("tinyrenderer", "embree")
"""The camera's renderers (:attr:`harness.sensor_models.camera.CameraConfig.renderer`); here, where the
command line and the data collection read them without loading the simulator."""
