"""What the report's words mean: written at the end of every report, and the reference for the code."""

DEFINITIONS = """\
- **Median over learners** counts a game without capture as slower than any capture, so a cell reads "no capture"
  when at least half the learners failed; the ``[min–max]`` range is over the learners that captured, and the
  number of failures is given beside it.
- **Median learner** (decision tables, membership functions, paths): the learners of a role are ranked by their
  best controller against the classical opponent over the evaluation starts — for the pursuer, fewest games
  without capture first, then the lowest mean capture time; for the evader the reverse — and the median learner
  is the one at position ⌊(n − 1) / 2⌋ of that ranking (the lower median).  Diverged learners are left out.
  Where both players learn (case 3), figures of a whole game use the pursuer's median learner.
- **Within 5 % of classical**: a learned pursuer counts if its capture time is ≤ 1.05 × the classical one at every
  evaluation start; a learned evader counts if the classical pursuer needs ≥ 0.95 × the classical time (or never
  catches it) at every start.  Starts where the classical pair itself ends without capture impose no condition.
- **Path distance** (case 3): for one car, the mean over the time steps t = 0, T, …, N·T of the Euclidean distance
  between its position in the learned game and its position in the classical game from the same start, where N is
  the length of the longer of the two games and a game that ended holds its final position.
"""
