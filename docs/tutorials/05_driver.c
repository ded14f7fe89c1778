/* Tutorial 5: call the exported controller from C.
 *
 * Reads lines "t zbar[0] ... zbar[29]" from the file named by argv[1], calls
 * tetherbar_controller_vehicle_command on each, and prints "code U1 U2 omega_r[0..5]
 * margins[0..5]" with 17 significant digits (enough to round-trip a double). */
#include <stdio.h>

#include "tetherbar_controller.h"

int main(int argc, char **argv) {
  double t, zbar[TETHERBAR_CONTROLLER_ZBAR_SIZE], U[2], omega_r[6], margins[6];
  FILE *in;
  int i, code;
  if (argc != 2 || (in = fopen(argv[1], "r")) == NULL) {
    fprintf(stderr, "usage: %s STATES_FILE\n", argv[0]);
    return 2;
  }
  while (fscanf(in, "%lf", &t) == 1) {
    for (i = 0; i < TETHERBAR_CONTROLLER_ZBAR_SIZE; ++i) {
      if (fscanf(in, "%lf", &zbar[i]) != 1) {
        fprintf(stderr, "%s: a line with fewer than 31 numbers\n", argv[1]);
        return 3;
      }
    }
    code = tetherbar_controller_vehicle_command(t, zbar, U, omega_r, margins);
    printf("%d %.17g %.17g", code, U[0], U[1]);
    for (i = 0; i < 6; ++i) printf(" %.17g", omega_r[i]);
    for (i = 0; i < 6; ++i) printf(" %.17g", margins[i]);
    printf("\n");
  }
  fclose(in);
  return 0;
}
