"""The hardware side: BRUCE-CAN codec and driver, LCM messages, robot block."""
