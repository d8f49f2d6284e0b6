# One neighbour j of robot i: its exact state relative to robot i (i minus j), world frame,
# no identity of j (docs/CONTRACT.md, NeighborRel).
float64[2] p   # p_i - p_j (m)
float64[2] v   # v_i - v_j (m/s)
