# dg::eval arrives with its issue (see docs/architecture.md); no target yet.
