/PROG  HUMREP_DIGITIZE
/ATTR
OWNER       = MNEDITOR;
COMMENT     = "move to the digitizing pose";
PROG_SIZE   = 0;
CREATE      = DATE 26-12-18  TIME 12:14:45;
MODIFIED    = DATE 26-12-18  TIME 12:14:45;
FILE_NAME   = ;
VERSION     = 0;
LINE_COUNT  = 3;
MEMORY_SIZE = 0;
PROTECT     = READ_WRITE;
TCD:  STACK_SIZE    = 0,
      TASK_PRIORITY = 50,
      TIME_SLICE    = 0,
      BUSY_LAMP_OFF = 0,
      ABORT_REQUEST = 0,
      PAUSE_REQUEST = 0;
DEFAULT_GROUP   = 1,*,*,*,*;
CONTROL_CODE    = 00000000 00000000;
/MN
   1:  UTOOL_NUM=1 ;
   2:  UFRAME_NUM=0 ;
   3:J P[1:move to the digitizing pose] 10% FINE ;
/POS
P[1:"move to the digitizing pose"]{
   GP1:
   UF : 0, UT : 1,
   J1=    0.000000 deg,   J2=   10.000000 deg,   J3=  -30.000000 deg,
   J4=    0.000000 deg,   J5=   30.000000 deg,   J6=    0.000000 deg
};
/END
