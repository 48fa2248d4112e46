"""Pure computation: model (1), the paper's time-optimal control problems (CPTD, CasADi),
dynamic allocation, the control strategy and guidance. No sockets, JSBSim, files or threads."""
