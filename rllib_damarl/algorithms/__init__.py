"""RLlib algorithms shipped by rllib-damarl."""
