"""Tools for people: the drive tool, an MV driven by hand (:mod:`.drive`), and the decision
situations and simulated drivers behind ``mixed-traffic drivers`` (:mod:`.decisions`)."""
