# C-level special functions and quadrature shared by the 3D kernels
# (see _special.pyx for the formulas and their references).

ctypedef double (*integrand)(double x, void* data, double* mag) noexcept nogil

cdef double phi(double x) noexcept nogil
cdef double phic(double x) noexcept nogil
cdef double phi_diff(double x1, double x2, double* mag) noexcept nogil
cdef double owens_t(double h, double a) noexcept nogil
cdef void gk15(integrand f, void* data, double lo, double hi, double* kron, double* err, double* mag) noexcept nogil
