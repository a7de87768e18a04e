"""The VDA 5050 transport."""
