"""What the robot's sensors are: their specifications (noise, rate, latency, resolution).

The models that produce readings from them live with the robot that has them (the
twin's in :mod:`snakeshape.sim.sensors`; hardware reads real parts).
"""

from snakeshape.sensing.spec import EncoderSpec, ImuSpec, RangeSensorSpec, SensorSpec, ServoSpec

__all__ = ["EncoderSpec", "ImuSpec", "RangeSensorSpec", "SensorSpec", "ServoSpec"]
