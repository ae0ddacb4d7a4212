# C-level entry points of the 3D polytope mass (see _mass3.pyx).

cdef int chol3(const double* S, double* L) noexcept nogil  # L: 18 doubles (double-double)
cdef void whiten3(const double* L, const double* m, const double* x, double* z) noexcept nogil
cdef double edge_mass(double h, double a, double c1, double c2, double floor, double* err) noexcept nogil
cdef double std_polytope_mass(const double* W, const double* nrm, const double* hh, int F,
                              const int* fstart, const int* fvert, double skip, double* err) noexcept nogil
cdef double std_polygon_mass_inplane(const double* W, const double* n, double h, int beyond, int k0, int k1,
                                     const int* fvert, double skip, double* err) noexcept nogil
cdef void whitened_facets(const double* L, const double* m, const double* A, const double* b, int F,
                          double* nrm, double* hh, double* lnorm) noexcept nogil
