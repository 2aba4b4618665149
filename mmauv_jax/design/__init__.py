"""Hardware and gains chosen together by gradient (`mmauv design`)."""
