"""MAVLink: the dialect, the wire codec with signing, tlogs, URLs, transports, messages.

The only package of the project that knows MAVLink message names and wire units, and
(in :mod:`companion.mavlink.dialect`) the only importer of pymavlink. Everything
outside it sees :class:`~companion.mavlink.message.Message` records and the
model types the :mod:`~companion.mavlink.messages` codecs turn them into.
"""
