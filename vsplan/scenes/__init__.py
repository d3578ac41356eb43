"""Diagrams and scenarios: the arm + camera station, servo loops, teaching by showing, scenario
files."""
