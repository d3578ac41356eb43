"""The closed loop in simulation: scenario files (`scenario`), the arm and its station (`arm`,
`station`), teaching by showing (`teach`), servo-loop diagrams (`servo`), the whole run from a
scenario to summary.json and log.npz (`simulation`) and its Meshcat replay (`replay`)."""
