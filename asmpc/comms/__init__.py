"""The acoustic communication model of thesis §4.6 (SPEC §10): numpy + stdlib only, so the onboard
side can use it later.

- :mod:`.modem`: modem presets (WHOI Micro-Modem-like rates, 80 … 5300 bit/s);
- :mod:`.channel`: the channel (delay, time stamps and window, stochastic loss incl. the
  distance/size model of LSTS DUNE's simulated modem, collisions); seeded, deterministic;
- :mod:`.buffer`: the receiver buffer ordered by time stamp;
- :mod:`.predictor`: a neighbour's state predicted by its model while data is missing or late.
"""

from asmpc.comms.buffer import ReceiverBuffer
from asmpc.comms.channel import AcousticChannel, Packet, dune_delivery_probability
from asmpc.comms.modem import PRESETS, ModemPreset
from asmpc.comms.predictor import NeighbourPredictor

__all__ = ["AcousticChannel", "Packet", "dune_delivery_probability", "ModemPreset", "PRESETS",
           "ReceiverBuffer", "NeighbourPredictor"]
