"""Pure maths of the paper: models (1)-(6), Fisher information (9)-(12), collision cone.

No I/O, no asyncio, no pymavlink: functions of numbers and numpy arrays only.
"""
