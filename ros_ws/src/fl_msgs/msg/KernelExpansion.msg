# One kernel expansion of a GP posterior mean, in the GP's normalised units (fl_learning.gp.expansion):
#   mu_j(x) = sum_m weights[j, m] * signal_variance[j] * exp(-1/2 sum_d (x_d - points[m, d])^2 / length_scales[j, d]^2)
# for the outputs j = 0 .. n-1 over m points z_m in R^d shared by the outputs. Arrays are row-major.
# Points are sent only when they change (fl_learning.model_points): a term without them names the
# earlier version whose same term sent them; m is then len(weights) / n.

uint32 dim                        # d, the input dimension
float64[] signal_variance         # sigma_f^2 per output (n)
float64[] length_scales           # l (n x d) [normalised input units]
float64[] points                  # z (m x d) [normalised input units]; empty if points_version is earlier
uint64 points_version             # the MismatchModel version that sent these points: its own, or an earlier one
float64[] weights                 # alpha (n x m)
