//! `portpilot-hil`: software- and hardware-in-the-loop — the simulator as a zenoh node, SIL orchestration, MCAP recording and replay, the NMEA 0183 bridge.
