/* QEMU mps2-an386 (Cortex-M4F): 4 MiB of flash at 0x0. The board has more SRAM, but the
   firmware is laid out as for a 64 KiB part, so the budget in memory-budget.md holds there. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4096K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
