"""gaitcli: clinical gait analysis with nullspace reference policies.

Implements Lin, Howard & Vijayakumar, "A novel approach for representing and
generalising periodic gaits", Robotica 2014: walking is modelled per phase k as
``u = A_k^+ b_k + N_k pi(x)``; a policy ``pi`` shared by healthy people is learnt
from many subjects, speeds and phases, and a new subject is scored by the
approximate policy difference (APD, Eqs. 10-11).
"""

__version__ = "0.1.0"
