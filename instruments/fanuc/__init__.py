"""FANUC R-30iA/iB controller: .LS programs, FTP, KAREL socket, simulated controller."""
