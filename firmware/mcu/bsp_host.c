// The host side of bsp.h, for the host build of the PIL app: standard output, exit, the command line.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bsp.h"

void bsp_write(const char* buf, size_t n) { fwrite(buf, 1, n, stdout); }

void bsp_exit(int status) {
  fflush(stdout);
  exit(status);
}

static char host_cmdline[256];

void bsp_host_set_cmdline(int argc, char** argv) {
  host_cmdline[0] = '\0';
  for (int i = 0; i < argc; ++i) {
    if (strlen(host_cmdline) + strlen(argv[i]) + 2 > sizeof host_cmdline) break;
    if (i) strcat(host_cmdline, " ");
    strcat(host_cmdline, argv[i]);
  }
}

int bsp_cmdline(char* buf, size_t n) {
  if (n == 0) return -1;
  strncpy(buf, host_cmdline, n - 1);
  buf[n - 1] = '\0';
  return 0;
}
