// I-WP on shared/docs/evolver/catalogue/iwp_run.fe (Brakke's frame, cube [-1,1]^3, a = 2): its own evolution
// to 96 facets, then the volume constraint dropped (the datafile holds a volume fraction that is not the minimal
// surface's, catalogue.md) and each level refined and solved by three Newton steps on the area, reporting in
// the benchmark's LEVEL format: 12 * patch area is the area per cubic cell of edge 1.
t0 := clock;
procedure level(integer lev) {
   printf "LEVEL %d facets %d vertices %d area %18.15f cellA(a=1) %18.15f clock %10.4f\n",
      lev, facet_count, vertex_count, total_area, 12*total_area, clock - t0;
};
quiet on;
r; u; g 5; refine edge where valence==1; u; V; g 5; r; g 12; u; V;
unset body[1] target;
convert_to_quantities; hessian; hessian; hessian; level(2);
r; u; V; hessian; hessian; hessian; level(3);
r; u; V; hessian; hessian; hessian; level(4);
r; u; V; hessian; hessian; hessian; level(5);
r; hessian; hessian; hessian; level(6);
r; hessian; hessian; level(7);
r; hessian; hessian; level(8);
q
