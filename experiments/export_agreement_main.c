/* Replays angle readings (stdin: n, then n lines "phi1 phi2") through the exported controller. */
#include <stdio.h>
#include "furuta_controller.h"

int main(void)
{
    int n, k;
    double p1, p2;
    furuta_controller c;
    if (scanf("%d", &n) != 1) return 1;
    for (k = 0; k < n; ++k) {
        if (scanf("%lf %lf", &p1, &p2) != 2) return 1;
        if (k == 0) furuta_controller_init(&c, p1, p2);
        printf("%.17g\n", furuta_controller_step(&c, p1, p2));
    }
    return 0;
}
