"""Defaults the command line shows, in one numpy-free place (``granudisp --help`` imports it).

Each library module that uses one imports it from here, so the CLI's defaults are the library's.
"""

#: How 𝒟 is computed: closed form where one exists (auto), or forced.
METHODS = ("auto", "closed", "quadrature")
#: Regime thresholds on t_adv/t_mix (runout time over the true mixing time). Taylor's Gaussian
#: needs the layer mixed across its depth many times over (paper Sect. 2): the depth profile
#: decays as exp(-t/t_mix), so after 10 mixing times e^-10 ~ 5e-5 of it is left; below one
#: mixing time the patch has not mixed at all. Both are conventions, adjustable per run.
TAYLOR_RATIO = 10.0
MARGINAL_RATIO = 1.0
#: ``granudisp table enhancement --alpha``: the range of the paper's Fig. 2 in steps of 1/4.
ALPHA_SPEC = "0.5:3.5:0.25"
#: Resolution of a PNG figure [dots per inch].
DPI = 150
#: Seeds of the random numbers: ``granudisp verify`` (the paper's date, 2014-06-01) and the
#: particles of ``granudisp plot --particles``.
VERIFY_SEED = 20140601
PLOT_SEED = 1
#: ``estimate --samples``: the 5 %/95 % positions at the runout are computed on a random subsample
#: of this many valid samples. The band edges of a quantity from n samples are order statistics
#: whose own 95 % interval spans about ±1.96 sqrt(n q (1 - q)) ranks: ±6 ranks of 200 at q = 5 %
#: (reported with each band, :attr:`granudisp.uncertainty.Band.p05_interval`).
POSITION_SAMPLES = 200
#: Threads tracking particles in ``granudisp verify`` (the machine's two cores).
VERIFY_THREADS = 2
