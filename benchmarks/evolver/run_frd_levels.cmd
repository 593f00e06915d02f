// F-RD on shared/docs/evolver/catalogue/frd_run.fe: the datafile's own route (gg evolves the adjoint's fixed
// quadrilateral, adjoint and frame map it into the tetrahedron |y| <= x <= z <= a/4, Brakke's frame with
// a = 4), then each level refined and solved by Newton steps on the area, as frd.cmd does without its
// diagnostics, reporting in the benchmark's LEVEL format: 12 * patch area is the area per cubic cell of edge 1.
t0 := clock;
procedure level(integer lev) {
   printf "LEVEL %d facets %d vertices %d area %18.15f cellA(a=1) %18.15f clock %10.4f\n",
      lev, facet_count, vertex_count, total_area, 12*total_area, clock - t0;
};
quiet on;
gg; adj; frame;
g 5; V; V; g 5; hessian; hessian; hessian; level(3);
r; hessian; hessian; hessian; level(4);
r; hessian; hessian; hessian; level(5);
r; hessian; hessian; level(6);
q
