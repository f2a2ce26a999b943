"""Everything the report quotes from the paper: its claims, verbatim, and its numbers (Table II, the
thresholds and delays its sentences name, its training budget and the preset of the authors' code)."""

from __future__ import annotations

# -- Fig. 4: the effect of delay awareness ---------------------------------------------------------
FIG4_QUOTE = '"DAMA outperforms other algorithms in all 3 tasks [...] while the vanilla DDPG has the worst performance"'
FIG4_CENTRAL = '"The result of cooperation communication shows the importance of centralized training"'

# -- Fig. 5: delay sensitivity ---------------------------------------------------------------------
FIG5_QUOTE = (
    '"In most cases, the delay-aware algorithm maintains higher performance than the delay-unaware '
    'algorithm, and the performance gap gets more significant as the delay time increases"'
)
FIG5_DEGRADE = '"as the delay time increases, both delay-aware and delay-unaware algorithms get degraded performance"'
FIG5_EXCEPTION = (
    '"The only exception is in Fig. 5c when the delay time is less than 0.2 seconds. The performance '
    'of the delay-unaware algorithm is slightly better"'
)
FIG5_EXCEPTION_TASK, FIG5_EXCEPTION_DT, FIG5_EXCEPTION_BELOW_S = "navigation", 0.1, 0.2  # Fig. 5c, "less than 0.2 s"

# -- the unsignalized intersection -----------------------------------------------------------------
INT_QUOTE = '"delay-awareness drastically improves the performance of vehicles, both in success rate and crash rate"'
INT_MA40 = '"under 0.8 seconds delay, the success rate is less than 40%" (delay-unaware)'
INT_MA40_DELAY_S, INT_MA40_SUCCESS_BELOW = 0.8, 0.4

# -- Table II: predator-prey cross-play ------------------------------------------------------------
T2_BEST = (
    '"with any delay time, the DAMA predator gets the highest touch number against the DDPG prey, '
    'while the DDPG predator gets the lowest touch number against the DAMA prey"'
)
T2_SHIFT = (
    '"When the delay time is relatively small as 0.2 s, the improvement of predator policies by utilizing '
    "multi-agent centralized training is larger than delay-awareness. When the delay time grows to 0.6 s, "
    'however, the situation is reversed"'
)
T2_SHIFT_SMALL_S, T2_SHIFT_LARGE_S = 0.2, 0.6

# Touches per episode (mean, std): delay -> prey's variant -> predators' variant.
TABLE2 = {
    0.2: {
        "DAMA": {"DAMA": (10.3, 2.1), "MA": (9.6, 2.0), "DA": (8.5, 1.9), "DDPG": (8.1, 1.8)},
        "MA": {"DAMA": (12.1, 2.3), "MA": (10.1, 2.1), "DA": (9.0, 2.1), "DDPG": (8.5, 1.8)},
        "DA": {"DAMA": (15.8, 2.9), "MA": (13.2, 2.7), "DA": (9.7, 2.0), "DDPG": (8.8, 1.8)},
        "DDPG": {"DAMA": (17.0, 3.2), "MA": (14.9, 2.9), "DA": (11.4, 2.2), "DDPG": (9.1, 1.9)},
    },
    0.4: {
        "DAMA": {"DAMA": (10.1, 1.9), "MA": (8.6, 1.7), "DA": (8.2, 1.7), "DDPG": (7.3, 1.6)},
        "MA": {"DAMA": (14.2, 2.8), "MA": (9.5, 2.0), "DA": (9.0, 1.8), "DDPG": (7.9, 1.8)},
        "DA": {"DAMA": (14.9, 2.9), "MA": (10.7, 2.2), "DA": (9.5, 1.9), "DDPG": (8.2, 1.8)},
        "DDPG": {"DAMA": (17.6, 3.3), "MA": (14.5, 2.9), "DA": (13.1, 2.5), "DDPG": (8.8, 1.9)},
    },
    0.6: {
        "DAMA": {"DAMA": (9.6, 1.9), "MA": (6.9, 1.7), "DA": (7.6, 1.7), "DDPG": (5.9, 1.6)},
        "MA": {"DAMA": (16.0, 3.1), "MA": (8.8, 2.0), "DA": (12.5, 2.4), "DDPG": (7.4, 1.7)},
        "DA": {"DAMA": (13.7, 2.9), "MA": (7.5, 1.7), "DA": (9.3, 1.9), "DDPG": (6.2, 1.6)},
        "DDPG": {"DAMA": (19.2, 3.8), "MA": (13.5, 2.8), "DA": (16.8, 3.4), "DDPG": (8.3, 1.8)},
    },
}

# -- settings --------------------------------------------------------------------------------------
PRESET = (
    "gamma 0.95, 2x64 actor and critic, Adam lr 0.01, tau 0.01, batch 1024, one update of every policy per 100 env "
    "steps, Gaussian exploration from 0.2 annealed linearly to 0 over 625k env steps: Fig. 4 and 5's runs end at "
    "0, Table II's 750k-step runs spend their last 125k steps at 0, the delay models' 200k-step runs end at 0.136, "
    "and the intersection anneals 0.4 to a floor of 0.2 over its 150k"
)
EPISODES, EPISODE_STEPS = 25_000, 25  # ours, for Fig. 4 and 5 (the paper gives their budget nowhere)
TABLE2_EPISODES = 30_000  # "All agents are trained with 30,000 episodes" (Table II)
