"""RLlib algorithms shipped by rllib-damarl: DAMA-DDPG (``dama_ddpg``) and DAMA-PPO (``dama_ppo``)."""
