"""ARMDOG raw HDF5 to LeRobotDataset conversion (see docs/armdog_conversion.md).

`convert(ConvertConfig(...))` runs a whole conversion; the modules below are usable alone:
`schema` (strict reader), `faults` (repair and quarantine), `align` (time grid), `writer`
(LeRobot features), `episode` (one file), `scan`, `convert`, `merge`, `splits`,
`datasheet` and `synthetic` (test and demo episodes).
"""

__version__ = "0.1.0"
